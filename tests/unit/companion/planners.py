"""A planner wrapper for daemon tests: delegates everything to a real planner, so a test
overrides only the call it breaks (an exception, a hang, an overrun)."""


class WrappedPlanner:
    def __init__(self, inner):
        self.inner = inner

    def shift(self, elapsed_s):
        self.inner.shift(elapsed_s)

    def reset(self):
        self.inner.reset()

    def use_autopilot(self, kind):
        self.inner.use_autopilot(kind)

    @property
    def loop_model(self):
        return self.inner.loop_model

    def plan(self, state, goal, field):
        return self.inner.plan(state, goal, field)
