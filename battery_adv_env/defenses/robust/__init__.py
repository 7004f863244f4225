"""`RobustMPCController` and its solvers: the MPC against the worst demand in a ball.

`controller` (the class), `_fast` (DAQP active sets and the secular equation),
`_qp`, `_socp` and `_sdp` (the formulations), `_jacobian` (its exact jacobian),
`_data` (the problem data) and `_worst_case` (the trust-region subproblem).
"""
