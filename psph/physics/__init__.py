"""Physics terms, one module per term (DESIGN.md section 1)."""
