"""SB3 policy classes of the package: the asymmetric actor-critic for privileged observations.

An env made with ``privileged=True`` observes ``Dict(policy=<what the vehicle knows>,
critic=<the simulator's ground-truth vector>)``. :class:`AsymmetricActorCriticPolicy` gives the
actor the ``policy`` entry alone and the value network both (the "asymmetric actor-critic" of
Pinto et al., 2018, and of legged_gym's privileged critic): the value estimate, used only in
training, may use what no real vehicle measures, while the policy that is deployed acts on the
estimator's output only. ``rvas-train --privileged`` trains it with PPO (or A2C); the saved model
loads with ``PPO.load`` as long as ``rvas_gym`` is importable, and the actor's output does not
depend on the ``critic`` entry (tested).
"""

from __future__ import annotations

from typing import Sequence

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class DictKeysExtractor(BaseFeaturesExtractor):
    """The flattened, concatenated Box entries ``keys`` of a Dict observation (the others dropped)."""

    def __init__(self, observation_space: spaces.Dict, keys: Sequence[str] = ("policy",)):
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError(f"DictKeysExtractor needs a Dict observation space, got {observation_space}")
        missing = [k for k in keys if k not in observation_space.spaces]
        if missing or not keys:
            raise ValueError(f"keys {list(keys)} not all in the observation's {list(observation_space.spaces)}")
        dim = sum(int(spaces.flatdim(observation_space[k])) for k in keys)
        super().__init__(observation_space, features_dim=dim)
        self.keys = tuple(keys)
        self.flatten = nn.Flatten()

    def forward(self, observations) -> th.Tensor:
        return th.cat([self.flatten(observations[k].float()) for k in self.keys], dim=1)


class _Towers(nn.Module):
    """Separate actor and critic MLPs on inputs of different sizes (SB3's ``MlpExtractor`` takes one
    input size for both)."""

    def __init__(self, pi_dim: int, vf_dim: int, net_arch, activation_fn, device):
        super().__init__()
        if isinstance(net_arch, dict):
            pi_layers, vf_layers = list(net_arch.get("pi", [])), list(net_arch.get("vf", []))
        else:
            pi_layers = vf_layers = list(net_arch)

        def mlp(dim, layers):
            mods = []
            for width in layers:
                mods += [nn.Linear(dim, width), activation_fn()]
                dim = width
            return nn.Sequential(*mods).to(device), dim

        self.policy_net, self.latent_dim_pi = mlp(pi_dim, pi_layers)
        self.value_net, self.latent_dim_vf = mlp(vf_dim, vf_layers)

    def forward(self, features):  # only reached with a shared extractor, which this policy never has
        raise RuntimeError("the asymmetric policy's actor and critic take different features")

    def forward_actor(self, features: th.Tensor) -> th.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: th.Tensor) -> th.Tensor:
        return self.value_net(features)


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """An actor-critic whose actor sees ``actor_keys`` of a Dict observation and whose critic sees
    ``critic_keys`` (default: ``("policy",)`` and ``("policy", "critic")``, the layout of
    ``privileged=True``). ``net_arch`` is SB3's (``dict(pi=[...], vf=[...])`` or one list for both);
    the features extractors are always separate (``share_features_extractor`` is ignored)."""

    def __init__(self, observation_space, action_space, lr_schedule, *args,
                 actor_keys: Sequence[str] = ("policy",), critic_keys: Sequence[str] = ("policy", "critic"),
                 **kwargs):
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError("AsymmetricActorCriticPolicy needs a Dict observation "
                             f"(make the env with privileged=True), got {observation_space}")
        self.actor_keys, self.critic_keys = tuple(actor_keys), tuple(critic_keys)
        kwargs.pop("features_extractor_class", None)
        kwargs.pop("features_extractor_kwargs", None)
        kwargs["share_features_extractor"] = False
        super().__init__(observation_space, action_space, lr_schedule, *args,
                         features_extractor_class=DictKeysExtractor, **kwargs)

    def make_features_extractor(self) -> DictKeysExtractor:
        # ActorCriticPolicy makes the actor's extractor first, then (not shared) the critic's
        keys = self.actor_keys if self.features_extractor is None else self.critic_keys
        return DictKeysExtractor(self.observation_space, keys)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = _Towers(self.pi_features_extractor.features_dim, self.vf_features_extractor.features_dim,
                                     self.net_arch, self.activation_fn, self.device)

    def _get_constructor_parameters(self) -> dict:
        data = super()._get_constructor_parameters()
        data.update(actor_keys=self.actor_keys, critic_keys=self.critic_keys)
        data.pop("features_extractor_class", None)
        data.pop("features_extractor_kwargs", None)
        return data
