"""Pure math of shape servoing: numpy arrays in, numpy arrays out. No I/O, no threads."""
