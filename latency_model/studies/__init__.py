"""latency_model/studies"""
