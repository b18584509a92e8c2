"""lab subpackage."""
