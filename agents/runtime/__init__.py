"""What every agent process runs on: the Zenoh node, the agent's context, clock, inbox and
loop, and the subscriptions that follow what it watches."""
