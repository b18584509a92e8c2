"""gap subpackage."""
