"""viewer subpackage."""
