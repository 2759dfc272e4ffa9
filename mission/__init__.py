"""The consensus layer and the shared vocabulary of Concord (the ground floor).

Pure: graphs and topology schedules, the thesis's protocols and their convergence
conditions, the network model, ideal-agent runs, and mission files (the only I/O).
"""
