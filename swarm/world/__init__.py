"""The world the UAVs search: survivors that walk and observers that report them."""
