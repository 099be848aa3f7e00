"""Small standalone nodes: the bag recorder and the sample publisher used for checks."""
