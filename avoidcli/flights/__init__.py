"""What flying a policy through a world is made of, above the simulator: the episodes record and DAgger
fly (episode_specs.py: which; episode_flight.py: one flown and written), the baselines' flights that
every eval reuses (baselines.py), and the forensics of each crash in closed loop (forensics.py)."""
