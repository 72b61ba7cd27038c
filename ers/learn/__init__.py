"""The learn layer: labelled ``datasets``, ``training`` and ``evaluation`` (DESIGN
section 5). Builds on every other layer of ``ers``; nothing in ``ers`` imports it. Never
imports the service, the worker or the model store's internals (publishing goes through
the store's public API).
"""
