# ossify_encoder: MeshAnimation -> Rig (Eigen).
