/*
 * Python start-up of the Python-backed units' FMI front end (telecosim).
 *
 * export_shim.c (the fmi2* entry points) calls load_python_runtime once per
 * process, before it loads pythonfmu's export library: that library leaves the
 * Python C API unresolved, so a host without Python must get libpython (and an
 * initialized interpreter) first. python_runtime.c has the details.
 *
 * It also resolves, at run time, the few Python C API functions of the front
 * end's fast path (python_api_resolve): the library is not linked against
 * libpython and includes no Python header, in a Python host and without one.
 */
#ifndef TELECOSIM_PYTHON_RUNTIME_H
#define TELECOSIM_PYTHON_RUNTIME_H

#include <stddef.h>

/* Makes the Python C API available to pythonfmu's library: nothing to do in a
 * Python host, else libpython is loaded with RTLD_GLOBAL and the interpreter
 * initialized (resources: the FMU's resources directory, for python_env.txt).
 * Returns 1 on success, with how the runtime was found in note (a debug log
 * line); 0 on failure, with the message for the FMI logger in error. */
int load_python_runtime(const char* resources, char* error, size_t error_size, char* note,
                        size_t note_size);

/* ---- the Python C API of the fast path (export_shim.c), resolved at run time ---- */
typedef struct PyObj PyObj;                 /* PyObject, opaque here */

/* Py_buffer as CPython 3.x lays it out (stable since 3.3): a memoryview over a C array. */
typedef struct {
    void* buf;
    PyObj* obj;
    ptrdiff_t len;
    ptrdiff_t itemsize;
    int readonly;
    int ndim;
    const char* format;
    ptrdiff_t* shape;                        /* NULL: len / itemsize */
    ptrdiff_t* strides;                      /* NULL: itemsize */
    ptrdiff_t* suboffsets;
    void* internal;
} PyBufferInfo;

typedef struct {
    int (*gil_ensure)(void);                                 /* PyGILState_Ensure */
    void (*gil_release)(int);                                /* PyGILState_Release */
    PyObj* (*memoryview)(const PyBufferInfo*);               /* PyMemoryView_FromBuffer */
    PyObj* (*call_method)(PyObj*, PyObj*, ...);              /* PyObject_CallMethodObjArgs, NULL-terminated */
    PyObj* (*intern)(const char*);                           /* PyUnicode_InternFromString */
    int (*is_true)(PyObj*);                                  /* PyObject_IsTrue */
    void (*inc_ref)(PyObj*);                                 /* Py_IncRef */
    void (*dec_ref)(PyObj*);                                 /* Py_DecRef (NULL-safe) */
    PyObj* (*from_double)(double);                           /* PyFloat_FromDouble */
    PyObj* (*from_ulong)(unsigned long);                     /* PyLong_FromUnsignedLong */
    long (*as_long)(PyObj*);                                 /* PyLong_AsLong */
    unsigned long (*thread_ident)(void);                     /* PyThread_get_thread_ident */
    PyObj* (*sys_get)(const char*);                          /* PySys_GetObject (borrowed) */
    int (*sys_set)(const char*, PyObj*);                     /* PySys_SetObject */
    PyObj* (*dict_new)(void);                                /* PyDict_New */
    int (*dict_set)(PyObj*, PyObj*, PyObj*);                 /* PyDict_SetItem */
    PyObj* (*dict_get)(PyObj*, PyObj*);                      /* PyDict_GetItem (borrowed) */
    int (*dict_del)(PyObj*, PyObj*);                         /* PyDict_DelItem */
    ptrdiff_t (*list_size)(PyObj*);                          /* PyList_Size */
    PyObj* (*list_item)(PyObj*, ptrdiff_t);                  /* PyList_GetItem (borrowed) */
    int (*list_set_slice)(PyObj*, ptrdiff_t, ptrdiff_t, PyObj*); /* PyList_SetSlice */
    PyObj* (*get_attr)(PyObj*, PyObj*);                      /* PyObject_GetAttr */
    PyObj* (*repr)(PyObj*);                                  /* PyObject_Repr */
    const char* (*utf8)(PyObj*);                             /* PyUnicode_AsUTF8 */
    void (*err_fetch)(PyObj**, PyObj**, PyObj**);            /* PyErr_Fetch */
    void (*err_clear)(void);                                 /* PyErr_Clear */
    PyObj* none;                                             /* &_Py_NoneStruct */
    PyObj* true_;                                            /* &_Py_TrueStruct */
    PyObj* false_;                                           /* &_Py_FalseStruct */
} PythonApi;

/* Fills api from the process's global symbols (after load_python_runtime succeeded).
 * Returns 1, or 0 with the first missing function named in why. */
int python_api_resolve(PythonApi* api, char* why, size_t why_size);

#endif /* TELECOSIM_PYTHON_RUNTIME_H */
