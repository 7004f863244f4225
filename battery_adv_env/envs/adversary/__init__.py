"""`AdversaryEnv`: the attacker's MDP around `BatteryStorageEnv` and a victim controller.

`env` (the env and its argument checks), `spaces` (action and observation maps,
shared with the learned attack), `basis` (the "peak" map), `reward` (targets and
reward scale), `victim` (inner env, victim, one-shot score), `registry` (the
registered ``BatteryAdv/Adversary*-v0`` ids). The public names are exported by
`battery_adv_env.envs`.
"""
