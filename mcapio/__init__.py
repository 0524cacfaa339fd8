"""Recording I/O: the MCAP files a mission leaves, written and read in one module."""
