"""Domain configs built from validated params sections, one module per concern so that a stage
depends only on the domain code it builds (the schema itself imports none)."""
