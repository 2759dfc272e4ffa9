"""The consensus maths, pure: graphs and their schedules, the network between agents, the
rounds of a synchronous mission, the agents' linear models, the convergence conditions,
ideal-agent runs and the two verdicts (the vehicles met; the protocol agreed)."""
