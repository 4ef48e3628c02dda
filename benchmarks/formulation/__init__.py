"""The formulation study: the ladder from the paper's formulation to the tracking one."""
