"""Offline replay: wheel states out of a bag, through the node's alignment policy and the
core, into the wrenches and patch states the node would have published.

``inputs`` finds or maps the input series (``--map``), ``engine`` aligns and evaluates them
(the same ``InputSync`` and ``TyreModel`` as the node), ``output`` writes a rosbag2 MCAP and
CSV.
"""
