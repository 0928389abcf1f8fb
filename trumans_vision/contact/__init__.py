"""Per-vertex contact: signed distances to scene pieces (``sdf`` on the host, ``torch_sdf`` on a device, both
running the one arithmetic of ``kernels`` over the tree layout of ``tree``; ``meshes`` splits a scene into
pieces), label transfer between SMPL and SMPL-X (``transfer``), and geodesic distances on body meshes
(``geodesic``). Import from the submodules."""
