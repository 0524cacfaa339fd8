"""Space and motion: the grid, compass bearings, tracks, and coverage as runs of cells."""
