# ossify_runtime
