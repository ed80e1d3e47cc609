"""Controllers for the RVAS environments, behind one interface: ``act(obs, info) -> action`` and
``reset()``.

They read only the observation (what the policy could see: the estimator's output), never the
ground truth in ``info``, unless built with ``oracle=True`` (for ablations).

* :class:`FrictionCircleController`: the friction-circle torque distribution (K. Yi et al.).
* :class:`EqualTorqueController`: the same upper layer, equal torque per side.
* :class:`SlipPIController`: equal torque per side with a per-wheel slip-ratio PI limiter.
* :class:`SB3PolicyController`: a saved Stable-Baselines3 policy; :func:`load_agent` the shipped
  one of an env's id (``rvas_gym/agents/<env id>/<algo>/``).
"""

from rvas_gym.controllers.library import (CONTROLLERS, Controller, EqualTorqueController,
                                          FrictionCircleController, SB3PolicyController, SlipPIController,
                                          agent_path, controller_modes, env_modes, load_agent, make_controller)

__all__ = ["Controller", "FrictionCircleController", "EqualTorqueController", "SlipPIController",
           "SB3PolicyController", "CONTROLLERS", "make_controller", "load_agent", "agent_path",
           "controller_modes", "env_modes"]
