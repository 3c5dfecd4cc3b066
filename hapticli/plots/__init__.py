"""Pictures (matplotlib, Agg): what people would rather look at than read."""
