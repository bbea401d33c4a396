"""A named study: the plan of every grid a report needs, its cost estimates, and the runner."""
