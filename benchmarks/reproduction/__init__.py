"""The paper reproduction: MDP and POMDP Q-learning, FAA, PID, no control (``make main``)."""
