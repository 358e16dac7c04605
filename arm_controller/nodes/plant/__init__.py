"""The ``plant`` node: a lockstep node and a real-time node over one command guard."""
