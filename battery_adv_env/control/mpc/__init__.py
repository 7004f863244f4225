"""The constrained MPC of Eq. (10): `MPCController` and the parts it is made of.

`controller` (the class), `data` (the fixed arrays the kernels read), `bounds`
(validation of the constraint data), `warm_start` (the active set kept across
calls), `fallback` (the reference solver and least violation), `batch` /
`batch_act` (N problems in one call). The public names are
exported by `battery_adv_env.control`.
"""
