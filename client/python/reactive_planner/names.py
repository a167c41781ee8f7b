"""Service names derived from the base name (mirror of ``rp_proto::names``)."""

DEFAULT_SERVICE = "rp/plan"


def request_response(service: str) -> str:
    """Request-response service: SceneSnapshot in, PlanResponse out."""
    return service


def request_event(service: str) -> str:
    """Event service clients notify after sending a request."""
    return f"{service}/request"


def client_event(service: str, client_port_id: int) -> str:
    """Per-client event service the daemon notifies on a response."""
    return f"{service}/client/{client_port_id:032x}"


def status(service: str) -> str:
    """The daemon's status topic."""
    return f"{service}/status"
