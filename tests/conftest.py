"""Shared test setup: one torch thread (small MLPs on a 2-core machine), scripted test environments, a strict zoo hook.

``SB3_CVAR_ZOO_HOOK_STRICT=1`` (see ``sb3_cvar_zoo_hook``): a part of sb3-cvar's RL Zoo hook that fails to apply
raises instead of warning, in this process (set before any test module imports ``rl_zoo3``) and in the zoo
subprocesses the tests start (they inherit ``os.environ``).
"""

from __future__ import annotations

import os

import torch

os.environ["SB3_CVAR_ZOO_HOOK_STRICT"] = "1"
torch.set_num_threads(1)
