"""The closed-loop evaluation: one policy on the truth and on the radar estimate, same
seeds (`evaluate`), and the episode rollout."""
