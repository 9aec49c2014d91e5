"""hmjax: natural head motion for conversational agents that speak with synthetic speech."""

__version__ = "0.1.0"
