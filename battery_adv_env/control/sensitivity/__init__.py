"""Exact sensitivities of a plan: ``d u* / d S_hat`` and ``d u* / d x0`` from one solve.

`implicit` differentiates the MPC's KKT system on its active set, `state` gives
both sensitivities of any controller's plan, `plan_active_set` reads the active
set off a plan's multipliers (`implicit.first_action_rows` gives the first row alone).
"""
