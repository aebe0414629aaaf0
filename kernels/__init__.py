"""Warp kernels (installed as ``nbv_mj.kernels``): TSDF fusion and rear-side information gain."""
