"""Start states: placement, lattices, Lubachevsky-Stillinger compression, prepared files."""
