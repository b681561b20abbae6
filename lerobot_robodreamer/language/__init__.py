"""Language utilities: split robot instructions into RoboDreamer's compositional components."""

from .parser import PARSER_VERSION, parse_instruction

__all__ = ["PARSER_VERSION", "parse_instruction"]
