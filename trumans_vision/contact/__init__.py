"""Per-vertex contact: signed distances to scene pieces (``sdf``), label transfer between SMPL and SMPL-X
(``transfer``), and geodesic distances on body meshes (``geodesic``). Import from the submodules."""
