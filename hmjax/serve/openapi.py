"""The OpenAPI 3.1 description of ``hmjax serve``'s HTTP endpoints (``GET /openapi.json``).

The WebSocket endpoints cannot be described in OpenAPI; the document's description points
to their protocol (:mod:`hmjax.serve.session`, and the README).
"""

from __future__ import annotations

from hmjax.live.agent.options import FPS, MAX_EXPRESSIVENESS
from hmjax.serve.config import Limits

__all__ = ["openapi_spec"]

_ERROR = {
    "type": "object",
    "required": ["error"],
    "properties": {"error": {"type": "string", "description": "what was wrong"}},
}
_ANGLES = {
    "type": "array",
    "description": f"one [pitch, yaw, roll] row in degrees per frame at {FPS:g} fps",
    "items": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
}


def _error(description: str) -> dict:
    return {
        "description": description,
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}},
    }


def openapi_spec(limits: Limits, voices: list[str]) -> dict:
    """The document, with this server's limits and voices."""
    speak_request = {
        "type": "object",
        "required": ["text"],
        "additionalProperties": False,
        "properties": {
            "text": {"type": "string", "maxLength": limits.max_text_chars},
            "voice": {
                "type": "string",
                "description": "a served voice (default: the server's first)",
                "examples": voices,
            },
            "expressiveness": {
                "type": "number",
                "minimum": 0,
                "maximum": MAX_EXPRESSIVENESS,
                "default": 1.0,
                "description": "0 still, 1 the training corpus' amplitude, above 1 exaggerated",
            },
        },
    }
    speak_response = {
        "type": "object",
        "required": ["sample_rate", "audio_wav_base64", "fps", "angles", "voice", "frames"],
        "properties": {
            "sample_rate": {"type": "integer"},
            "audio_wav_base64": {"type": "string", "contentEncoding": "base64"},
            "fps": {"type": "number", "const": FPS},
            "angles": _ANGLES,
            "voice": {"type": "string"},
            "duration_s": {"type": "number"},
            "frames": {"type": "integer"},
            "expressiveness": {"type": "number"},
        },
    }
    model = {
        "type": "object",
        "required": ["voice", "aliases", "condition", "name"],
        "properties": {
            "voice": {"type": "string"},
            "aliases": {"type": "array", "items": {"type": "string"}},
            "condition": {"type": "string"},
            "name": {"type": "string"},
        },
    }
    worker = {
        "type": "object",
        "required": ["pid", "alive", "state", "streams"],
        "properties": {
            "pid": {"type": ["integer", "null"]},
            "alive": {"type": "boolean"},
            "state": {"enum": ["starting", "ready", "failed", "dead"]},
            "streams": {"type": "integer"},
        },
    }
    health = {
        "type": "object",
        "required": ["status", "models", "default_voice", "streams", "workers", "limits"],
        "properties": {
            "status": {
                "enum": ["ok", "degraded"],
                "description": "degraded (HTTP 503): a compute worker is missing and being "
                "started again",
            },
            "models": {"type": "array", "items": {"$ref": "#/components/schemas/Model"}},
            "default_voice": {"type": "string"},
            "streams": {"type": "integer", "description": "WebSocket streams open now"},
            "workers": {"type": "array", "items": {"$ref": "#/components/schemas/Worker"}},
            "restarts": {"type": "integer", "description": "replacement workers started"},
            "limits": {"type": "object", "additionalProperties": {"type": "number"}},
        },
    }
    auth = [{"bearer": []}, {"query": []}, {"cookie": []}]
    health_body = {"application/json": {"schema": {"$ref": "#/components/schemas/Health"}}}
    guarded = {
        "401": _error("missing or wrong token"),
        "403": _error("origin not allowed"),
        "408": _error(f"the request's headers took over {limits.header_s:g} s"),
        "421": _error("a Host this server does not answer to"),
    }
    return {
        "openapi": "3.1.0",
        "info": {
            "title": "hmjax serve",
            "version": "1",
            "description": (
                "Head motion for speech (jDBN, Sadoughi & Busso 2016). The WebSockets "
                "/v1/stream (int16 PCM in, head frames out) and /v1/speak-stream (text in, TTS "
                "audio and head frames out) are described in the README and in "
                "hmjax.serve.session."
            ),
        },
        "paths": {
            "/healthz": {
                "get": {
                    "summary": "the server is up and its models are warm",
                    "responses": {
                        "200": {"description": "ok: every worker is ready", "content": health_body},
                        "503": {"description": "degraded", "content": health_body},
                        **guarded,
                    },
                }
            },
            "/v1/speak": {
                "post": {
                    "summary": "speak a text: its TTS audio and head motion",
                    "requestBody": {
                        "required": True,
                        "content": {
                            "application/json": {
                                "schema": {"$ref": "#/components/schemas/SpeakRequest"}
                            }
                        },
                    },
                    "responses": {
                        "200": {
                            "description": "the audio (16-bit WAV) and 120 fps angles",
                            "content": {
                                "application/json": {
                                    "schema": {"$ref": "#/components/schemas/SpeakResponse"}
                                }
                            },
                        },
                        "400": _error(
                            "not a JSON object: malformed, nested too deeply, a number out of "
                            "range, NaN, a repeated key"
                        ),
                        **guarded,
                        "408": _error(
                            f"the headers took over {limits.header_s:g} s or the body over "
                            f"{limits.body_s:g} s"
                        ),
                        "413": _error(
                            f"body over {limits.max_body_bytes} bytes or text over "
                            f"{limits.max_text_chars} characters"
                        ),
                        "415": _error("a body that is not application/json (UTF-8)"),
                        "422": _error(
                            "a value that cannot be used (unknown field or voice, text that "
                            "is not Unicode, ...)"
                        ),
                        "503": _error(
                            f"{limits.max_speak_requests} requests in progress, or no worker "
                            "running"
                        ),
                    },
                }
            },
            "/openapi.json": {
                "get": {
                    "summary": "this document",
                    "responses": {"200": {"description": "OpenAPI 3.1"}, **guarded},
                }
            },
        },
        "components": {
            "schemas": {
                "Error": _ERROR,
                "SpeakRequest": speak_request,
                "SpeakResponse": speak_response,
                "Model": model,
                "Health": health,
                "Worker": worker,
            },
            "securitySchemes": {
                "bearer": {"type": "http", "scheme": "bearer"},
                "query": {"type": "apiKey", "in": "query", "name": "token"},
                "cookie": {"type": "apiKey", "in": "cookie", "name": "hmjax_token"},
            },
        },
        "security": [*auth, {}],
    }
