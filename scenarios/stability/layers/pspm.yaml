# Variant: PSPM (Lee & Huang 2010), the base files' own layer; an empty overlay.
{}
