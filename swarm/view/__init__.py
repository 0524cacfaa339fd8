"""The view: the Foxglove scene and the derived channels of a mission."""
