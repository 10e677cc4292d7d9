"""Gymnasium environments of the paper's robot (the optional extra ``rl``; docs/control.md,
Gymnasium). Importing this package imports gymnasium and registers ``ccdyn/Reach-v0`` and
``ccdyn/Track-v0`` (``gymnasium.make``; ``gymnasium.make_vec(..., vectorization_mode=
"vector_entry_point")`` gives the batched :class:`TendonVectorEnv`). ``import ccdyn_gen``
does not import it."""
try:
    import gymnasium
except ImportError as exc:   # pragma: no cover - the extra is not installed
    raise ImportError("ccdyn_gen.envs needs gymnasium: pip install 'ccdyn[rl]'") from exc

from .environments import ReachEnv, TendonEnv, TrackEnv
from .plant import tendon_robot
from .vector import ReachVectorEnv, TendonVectorEnv, TrackVectorEnv

__all__ = ["ReachEnv", "TrackEnv", "TendonEnv", "ReachVectorEnv", "TrackVectorEnv",
           "TendonVectorEnv", "tendon_robot"]


def _register():
    for name, task in (("Reach", "reach"), ("Track", "track")):
        env_id = f"ccdyn/{name}-v0"
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(env_id, entry_point=f"ccdyn_gen.envs.environments:{name}Env",
                           vector_entry_point=f"ccdyn_gen.envs.vector:{name}VectorEnv",
                           disable_env_checker=False)


_register()
