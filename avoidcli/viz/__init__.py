"""`avoid view`: what the drone saw and did, as Rerun recordings (the optional extra ``avoidcli[viz]``).

Nothing of the stages imports this package: it reads the files the stages wrote (episode files,
eval folders) and logs them with ``rerun-sdk``; without the extra, ``avoid view`` says what to install.

Entities of a recording (the blueprint, ``rrd.blueprint``, lays them out)::

    camera                 the RGB frame at each tick (episodes)
    network_input          the frames of the clip the network read, at its resolution, oldest left
                           (every frame_stride-th where the network strides; episodes)
    network_motion         the frame differences it read (model.motion_lags), a row per lag, under the
                           same frames: 128 no change, half a grey level a level (episodes)
    map/walls, map/goal    the corridor's walls and goal line (static), in metres, x along the corridor
    map/obstacles          each obstacle's outline in its grey (static; moving ones drawn where they start)
    map/obstacle_paths     a moving obstacle's path across the corridor (static)
    map/trajectory         the flight, coloured by the command flown (left, right, straight)
    map/disagreement       the ticks where the command flown was not the labeller's (noise, the network)
    map/crash              the crash point and map/hit the obstacle hit (crashes only)
    series/heading_deg, series/clearance_m, series/command, series/label, series/controller, series/depth_m/<bin>
    events                 the outcome, noise bursts, takeovers and hand-backs (text log)

An eval folder gives one recording with a ``world`` timeline (world i at i) and per policy
``map/<policy>/trajectory``; every entity is documented where it is logged.
"""
