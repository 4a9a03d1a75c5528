"""
A trained-network oracle for Robot Push Multi, shipped with the package: an MLP distilled from the scripted expert
by DAgger (``benchmarks/distill_oracle.py`` trains it and measures it; ``benchmarks/RESULTS.md`` section 7.2). The
paper's "perfect oracle" is a trained agent, a smooth policy, where the scripted expert is a switching controller.

The oracle teachers take it by name: ``OracleTeacher(env, policy="distilled")`` on the continuous task, and
``DiscreteOracleTeacher(env, policy="distilled")`` on the discrete one, where its action is mapped to the nearest
entry of the env's action table (as the discrete expert's is). In a zoo YAML entry::

    env_wrapper:
      - sb3_cair.teachers.DiscreteOracleTeacher:
          policy: distilled

Files are torch files of tensors only (weights, input statistics, sizes), loaded with ``weights_only=True``.
"""

from __future__ import annotations

import os
from importlib import resources
from typing import Any

import numpy as np

#: The name the oracle teachers accept for the shipped network.
DISTILLED = "distilled"
#: What a file saved by :meth:`DistilledOracle.save` says it is.
KIND = "sb3_cair.distilled_oracle"
#: The shipped network (package data).
SHIPPED = "robot_push_multi_oracle.pt"


def build_net(n_in: int, n_out: int, net_arch: list[int]) -> Any:
    """The oracle's network: ReLU layers of ``net_arch`` widths, a tanh output in [-1, 1]."""
    from torch import nn

    layers: list[nn.Module] = []
    for width in net_arch:
        layers += [nn.Linear(n_in, width), nn.ReLU()]
        n_in = width
    return nn.Sequential(*layers, nn.Linear(n_in, n_out), nn.Tanh())


class DistilledOracle:
    """
    A distilled oracle: ``obs -> action`` (one observation or a batch), deterministic; inputs standardized by the
    statistics of the states it was fitted on.

    :param net: the network (from :func:`build_net`)
    :param mean: the input mean it was fitted with
    :param std: the input standard deviation it was fitted with
    :param net_arch: the hidden layers' widths (saved with it)
    """

    def __init__(self, net: Any, mean: np.ndarray, std: np.ndarray, net_arch: list[int]):
        self.net, self.net_arch = net, list(net_arch)
        self.mean, self.std = np.asarray(mean, dtype=np.float32), np.asarray(std, dtype=np.float32)

    def __call__(self, obs: Any) -> np.ndarray:
        import torch as th

        obs = np.asarray(obs, dtype=np.float32)
        with th.no_grad():
            action = self.net(th.as_tensor((np.atleast_2d(obs) - self.mean) / self.std)).numpy()
        return action[0] if obs.ndim == 1 else action

    def save(self, path: str | os.PathLike) -> None:
        import torch as th

        os.makedirs(os.path.dirname(os.fspath(path)) or ".", exist_ok=True)
        th.save({"kind": KIND, "state_dict": self.net.state_dict(), "mean": th.as_tensor(self.mean),
                 "std": th.as_tensor(self.std), "net_arch": self.net_arch}, path)  # fmt: skip

    @classmethod
    def load(cls, path: str | os.PathLike) -> DistilledOracle:
        """Load a file written by :meth:`save` (a ValueError saying so for any other file)."""
        import torch as th

        why = f"{os.fspath(path)} is not a distilled oracle (a file saved by DistilledOracle.save, as distill_oracle.py does)"
        try:
            data = th.load(path, weights_only=True)
        except Exception as error:
            raise ValueError(f"{why}: {type(error).__name__}: {error}"[:600]) from None
        if not isinstance(data, dict) or data.get("kind") != KIND:
            raise ValueError(why + ".")
        mean, std = data["mean"].numpy(), data["std"].numpy()
        net = build_net(len(mean), data["state_dict"][next(reversed(data["state_dict"]))].shape[0], data["net_arch"])
        net.load_state_dict(data["state_dict"])
        net.eval()
        return cls(net, mean, std, data["net_arch"])


def shipped_oracle() -> DistilledOracle:
    """The distilled oracle shipped with the package (Robot Push Multi's flat observation, both readings)."""
    with resources.as_file(resources.files("sb3_cair.teachers").joinpath("data", SHIPPED)) as path:
        return DistilledOracle.load(path)
