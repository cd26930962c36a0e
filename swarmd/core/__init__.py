"""The pure protocol core: stdlib and numpy only, no I/O, no clocks, no global randomness."""
