"""Attacks on a whole receding-horizon episode, and the differentiated closed loop under them.

`rollout` differentiates one closed-loop episode, `closed_loop` is the white-box
`ClosedLoopAttack`, `online` the step-by-step `OnlineAttack`, and `replay` the
`ReplayAttack` that plays an episode attack's forecasts back through the env.
The public names are exported by `battery_adv_env.attacks`.
"""
