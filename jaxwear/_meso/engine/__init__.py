"""The mesoscale engine: a differentiable 2D discrete model of the bonded matrix abraded by debris.

``model`` assembles bodies, segments, nodes, bonds and laws; ``state`` holds what changes;
``kinematics`` the rigid-body geometry; ``detection`` the periodic cell list and the fixed-capacity
node-to-segment neighbour list; ``step`` one explicit step; ``run`` chunks, frames, checkpoints,
the differentiable rollout and the C.1.1.4 checks; ``outputs`` wear and damage levels, counts,
roughness; ``elastic`` the compression test of the bonded matrix; ``scene`` the RVE scene from
a TOML file; ``acceleration`` fatigue cycle jumping and the invariants every run reports.
"""
