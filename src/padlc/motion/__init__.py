"""Render: BVH clip database, motion graph, path following (Hao & Lin §4)."""
