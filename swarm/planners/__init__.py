"""The planners: the partition (Voronoi and power diagram), the lawnmower, WBE, pmap."""
