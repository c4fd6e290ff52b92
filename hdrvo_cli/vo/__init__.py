"""Visual-odometry evaluation: front-end metrics, trajectories, ATE, external VO runs."""
