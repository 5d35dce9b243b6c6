"""A THB map out of thbcad: exact tensor-product B-spline patches, and meshes carrying quality fields."""
