"""quadformation: leader-follower quadrotor formations under T-S fuzzy PDC/LQR control on MuJoCo.

Implements Saif et al., "Multi-Model Fuzzy Formation Control of UAV Quadrotors". See
README.md and docs/model.md.
"""

import os as _os

# MuJoCo picks its OpenGL backend when it is first imported. This is the one place the
# project chooses it: EGL renders off-screen with no display (GPU or Mesa's llvmpipe).
# A user's own MUJOCO_GL wins.
_os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
