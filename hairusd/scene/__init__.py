"""The scene as hairusd sees it: prim records, the scene index and its filters."""
