"""The SAC implementation behind a name: Stable-Baselines3's (torch) or SBX's (JAX).

``sb3`` is :class:`stable_baselines3.SAC`, the reference. ``sbx`` is ``sbx.SAC`` from the
SB3 team's JAX package (``pip install -e ".[sbx]"``, PyPI ``sbx-rl``): the same
``OffPolicyAlgorithm`` machinery (replay buffer, ``learn``, callbacks, logger, ``save`` /
``load``) with the networks, losses and optimiser steps written in JAX and compiled by XLA.
``auto`` is ``sbx`` where it is installed, else ``sb3``.

Both take the same hyper-parameter names for everything :class:`SACConfig
<benchmarks.sac.sac_baseline.SACConfig>` sets (:func:`algorithm_kwargs`); what differs
(``target_update_interval`` only in SB3, ``policy_delay`` and ``qf_learning_rate`` only in
SBX, the entropy coefficient's step size, the weight initialisation, gSDE) is listed on the
docs' SAC page.

Devices: SB3 runs on a torch device (``auto``: CUDA when torch sees it). SBX runs where JAX
puts it: ``auto`` leaves JAX's own choice (a GPU when jaxlib has one, else the CPU),
``cpu`` and ``cuda[:N]`` set JAX's default device; its replay buffer is SB3's, on the CPU.
:func:`device_record` writes down what each ran on.

CPU threads: ``torch_threads`` sets torch's for SB3, and for SBX the XLA CPU backend's
(:func:`configure_jax_cpu`: matrix products on one thread when it is 1, as torch's;
computations run inline, without JAX's asynchronous CPU dispatch, since SBX waits for
every step's losses anyway). Both must be set before JAX starts its CPU backend; the
record says whether they were.
"""

from __future__ import annotations

import importlib.util
import os
import platform
import re
from pathlib import Path
from typing import Any

__all__ = ["BACKENDS", "DEVICES", "algorithm_kwargs", "check_backend_options",
           "configure_jax_cpu", "device_record", "load_model", "make_model", "parameter_counts",
           "resolve_backend", "resolve_device", "sac_class", "sbx_available", "use_device"]

BACKENDS = ("auto", "sb3", "sbx")
DEVICES = ("auto", "cpu", "cuda")
SBX_INSTALL = 'pip install -e ".[sbx]"'


def sbx_available() -> bool:
    """Whether the ``sbx`` package (PyPI ``sbx-rl``) can be imported."""
    return importlib.util.find_spec("sbx") is not None


def resolve_backend(name: str) -> str:
    """``auto`` -> ``sbx`` where installed, else ``sb3``; ``sbx`` must be installed.

    :raises ValueError: for another name, or ``sbx`` when it is not installed.
    """
    if name not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "auto":
        return "sbx" if sbx_available() else "sb3"
    if name == "sbx" and not sbx_available():
        raise ValueError(f"backend 'sbx' asked for, but the sbx package is not installed "
                         f"({SBX_INSTALL}); use --backend sb3")
    return name


def check_backend_options(backend: str, use_sde: bool) -> None:
    """Refuse what a backend does not implement.

    :raises ValueError: gSDE with ``sbx`` (its SAC actor has no state-dependent noise).
    """
    if backend == "sbx" and use_sde:
        raise ValueError("use_sde: SBX's SAC does not implement gSDE; use --backend sb3")


def configure_jax_cpu(threads: int) -> dict[str, Any]:
    """XLA's CPU threads (``XLA_FLAGS``) and inline CPU dispatch, for SBX on the CPU.

    Takes effect only if JAX has not started its backends yet (a fresh process: the command
    lines call this before anything else touches JAX); the returned record says so.

    :param threads: 1: XLA's matrix products on one thread
        (``--xla_cpu_multi_thread_eigen=false``), as ``torch_threads`` 1 for torch; more:
        XLA's own thread pool, as it comes.
    :return: ``{"xla_flags", "cpu_async_dispatch", "set_before_backend_start"}``.
    """
    import jax
    from jax._src import xla_bridge  # no public way to ask whether the backends started

    started = bool(getattr(xla_bridge, "backends_are_initialized", lambda: True)())
    if not started:
        flags = re.sub(r"--xla_cpu_multi_thread_eigen=\S+", "",
                       os.environ.get("XLA_FLAGS", "")).split()
        if int(threads) == 1:
            flags.append("--xla_cpu_multi_thread_eigen=false")
        os.environ["XLA_FLAGS"] = " ".join(flags)
        jax.config.update("jax_cpu_enable_async_dispatch", False)
    return {"xla_flags": os.environ.get("XLA_FLAGS") or None,
            "cpu_async_dispatch": _cpu_async_dispatch(),
            "set_before_backend_start": not started}


def _cpu_async_dispatch() -> bool:
    import jax

    return bool(jax.config.values["jax_cpu_enable_async_dispatch"])


def sac_class(backend: str) -> type:
    """The ``SAC`` class of a resolved backend."""
    if backend == "sbx":
        from sbx import SAC
    else:
        from stable_baselines3 import SAC
    return SAC


def resolve_device(name: str, backend: str = "sb3") -> str:
    """The device a backend will train on, checked before anything is built.

    SB3: ``auto`` -> ``cuda`` when torch sees a GPU, else ``cpu``. SBX: ``auto`` -> JAX's
    default device (``gpu:0``, ``cpu:0``, ...); ``cpu`` / ``cuda[:N]`` -> that JAX device.

    :raises ValueError: for ``cuda``/``cuda:N`` when the backend sees no such GPU, or a name
        that is not ``auto``, ``cpu``, ``cuda`` or ``cuda:N``.
    """
    if not (name in DEVICES or str(name).startswith("cuda:")):
        raise ValueError(f"device must be one of {DEVICES} or cuda:N, got {name!r}")
    if backend == "sbx":
        dev = _jax_device(name)
        return f"{dev.platform}:{dev.id}"
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name != "cpu" and not torch.cuda.is_available():
        raise ValueError(f"device {name!r} asked for, but torch sees no CUDA device; "
                         "use --device auto or cpu")
    return name


def _jax_device(name: str) -> Any:
    import jax

    if name == "auto":
        return jax.devices()[0]
    if name == "cpu":
        return jax.devices("cpu")[0]
    index = int(name.split(":")[1]) if ":" in name else 0
    try:
        gpus = jax.devices("gpu")
    except RuntimeError:
        gpus = []
    if index >= len(gpus):
        raise ValueError(f"device {name!r} asked for, but JAX sees {len(gpus)} GPU(s) (jaxlib "
                         "without CUDA installs as CPU only); use --device auto or cpu")
    return gpus[index]


def use_device(name: str, backend: str, threads: int = 1) -> str:
    """Make ``name`` the device the backend's next model is built and trained on.

    For SBX: first the CPU settings (:func:`configure_jax_cpu`, ``threads``), then an
    explicit ``cpu`` / ``cuda[:N]`` becomes JAX's default device (process-wide; one training
    per process); ``auto`` leaves JAX's choice. For SB3 the device is passed to the model.

    :return: the resolved device (:func:`resolve_device`).
    :raises ValueError: as :func:`resolve_device`.
    """
    if backend == "sbx":
        configure_jax_cpu(threads)
    resolved = resolve_device(name, backend)
    if backend == "sbx" and name != "auto":
        import jax

        jax.config.update("jax_default_device", _jax_device(name))
    return resolved


def algorithm_kwargs(cfg: Any, device: str) -> dict[str, Any]:
    """The constructor keywords of either backend's ``SAC`` from one configuration.

    Every name is the same in both; SBX's ``device`` is that of the SB3 base class (torch,
    unused by its JAX networks), so it is ``cpu``.

    :param cfg: a :class:`~benchmarks.sac.sac_baseline.SACConfig` (backend resolved).
    :param device: the resolved device (:func:`resolve_device`).
    """
    from stable_baselines3.common.utils import LinearSchedule

    lr: Any = cfg.learning_rate
    if cfg.lr_schedule == "linear":
        lr = LinearSchedule(cfg.learning_rate, 0.0, 1.0)  # rl-zoo3 "lin_": to 0 at the end
    ent_coef: Any = cfg.ent_coef if cfg.ent_coef == "auto" else float(cfg.ent_coef)
    return {
        "learning_rate": lr,
        "buffer_size": int(cfg.buffer_size),
        "learning_starts": int(cfg.learning_starts),
        "batch_size": int(cfg.batch_size),
        "tau": float(cfg.tau),
        "gamma": float(cfg.gamma),
        "train_freq": int(cfg.train_freq),
        "gradient_steps": int(cfg.gradient_steps),
        "ent_coef": ent_coef,
        "use_sde": bool(cfg.use_sde),
        "policy_kwargs": {"net_arch": [int(n) for n in cfg.net_arch]},
        "seed": int(cfg.seed),
        "device": "cpu" if cfg.backend == "sbx" else device,
    }


def make_model(cfg: Any, env: Any, device: str, tensorboard_log: str | None = None,
               verbose: int = 0) -> Any:
    """A new ``SAC`` of ``cfg.backend`` on ``env`` (an ``MlpPolicy``)."""
    return sac_class(cfg.backend)("MlpPolicy", env, tensorboard_log=tensorboard_log,
                                  verbose=verbose, **algorithm_kwargs(cfg, device))


def load_model(path: str | Path, backend: str, env: Any = None, device: str = "cpu") -> Any:
    """A saved ``SAC`` of either backend (``device`` is the torch one; SBX's is JAX's).

    :raises ValueError: for an SBX model when sbx is not installed.
    """
    if backend == "sbx" and not sbx_available():
        raise ValueError(f"{path} is an SBX model and the sbx package is not installed "
                         f"({SBX_INSTALL})")
    return sac_class(backend).load(str(path), env=env,
                                   device="cpu" if backend == "sbx" else device)


def parameter_counts(model: Any, backend: str) -> dict[str, int]:
    """Trainable numbers of the actor and of the critics together (target nets aside), to
    show that both backends train the same networks."""
    if backend == "sbx":
        import jax

        def count(tree: Any) -> int:
            return int(sum(leaf.size for leaf in jax.tree_util.tree_leaves(tree)))

        return {"actor": count(model.policy.actor_state.params),
                "critics": count(model.policy.qf_state.params)}
    return {"actor": int(sum(p.numel() for p in model.actor.parameters())),
            "critics": int(sum(p.numel() for p in model.critic.parameters()))}


def device_record(model: Any, backend: str) -> dict[str, Any]:
    """Where the model trained: backend, device (and GPU name), CPU threads, versions."""
    import stable_baselines3
    import torch

    record: dict[str, Any] = {"backend": backend}
    if backend == "sbx":
        import jax
        import jaxlib
        import sbx

        leaf = jax.tree_util.tree_leaves(model.policy.actor_state.params)[0]
        dev = next(iter(leaf.devices()))  # where the actor's weights are, not a setting
        record |= {"device": f"{dev.platform}:{dev.id}",
                   "gpu": dev.device_kind if dev.platform == "gpu" else None,
                   "jax": jax.__version__, "jaxlib": jaxlib.__version__,
                   "sbx": sbx.__version__,
                   "xla_flags": os.environ.get("XLA_FLAGS"),
                   "cpu_async_dispatch": _cpu_async_dispatch()}
    else:
        dev = str(model.device)
        record |= {"device": dev,
                   "gpu": torch.cuda.get_device_name(model.device)
                   if dev.startswith("cuda") else None}
    return record | {
        "torch_threads": int(torch.get_num_threads()),
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "machine": f"{platform.machine()} {platform.processor()}".strip(),
        "cpu_count": os.cpu_count(),
    }
