/* The PMAC text of the control cycle, compiled, on both sides of the link:
 *
 * - format_value: a number as the emulated PMAC prints it, hil_sim.framing.python_format_value's
 *   text for every float, made by the same CPython conversion (PyOS_double_to_string) that
 *   format() uses, and integers digit by digit as str(int) writes them, so the two agree
 *   character for character (tests/emulator/test_format_kernel.py). The cycle line's reply
 *   prints 14 numbers; in Python they took 9-15 % of its handling.
 * - split_slots: the emulator's cut of a host line into its shape and its numbers,
 *   hil_sim.plans.python_split_slots's, found by hand where the regex engine tried every
 *   position, the shape one str (tests/emulator/test_split_kernel.py).
 * - plain_floats: the loop's reading of a reply of plain decimals,
 *   umac_ctrl.pmac.codec.python_plain_floats's values, the doubles float() gives (short
 *   decimals exactly by one division, the rest by PyOS_string_to_double), or None where it
 *   gives None (tests/pmac/test_plain_floats.py).
 * - fixed_line: the loop's cycle line, umac_ctrl.pmac.codec.python_fixed_line's text,
 *   character for character (tests/pmac/test_fixed_line.py).
 * - run_plan: the emulator's run of a planned line of the cycle's grammar, the replies and
 *   state of hil_sim.plans's steps, or None before any change where those steps could
 *   refuse or look anything up differently (tests/emulator/test_plans.py). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

/* text (from PyOS_double_to_string, freed here) as a str, with trailing zeros and then a
 * trailing point cut off when strip: .rstrip("0").rstrip(".") */
static PyObject *taken(char *text, int strip) {
    Py_ssize_t n = (Py_ssize_t)strlen(text);
    if (strip) {
        while (n > 0 && text[n - 1] == '0') n--;
        if (n > 0 && text[n - 1] == '.') n--;
    }
    PyObject *out = PyUnicode_FromStringAndSize(text, n);
    PyMem_Free(text);
    return out;
}

/* The decimal digits of u written backwards to end, at least min_count of them (zeros in
 * front); returns where they start. 20 digits hold any 64-bit u. */
static char *decimal_digits(unsigned long long u, char *end, int min_count) {
    char *p = end;
    do {
        *--p = (char)('0' + u % 10);
        u /= 10;
    } while (u || end - p < min_count);
    return p;
}

/* str(n) for |n| < 1e15, written here: snprintf's "%lld" took about 1,100 instructions. */
static PyObject *integer_text(long long n) {
    char digits[24];
    unsigned long long u = n < 0 ? 0ULL - (unsigned long long)n : (unsigned long long)n;
    char *p = decimal_digits(u, digits + sizeof digits, 1);
    if (n < 0) *--p = '-';
    return PyUnicode_FromStringAndSize(p, digits + sizeof digits - p);
}

static PyObject *format_value(PyObject *self, PyObject *arg) {
    (void)self;
    double v = PyFloat_AsDouble(arg);
    if (v == -1.0 && PyErr_Occurred()) return NULL;
    if (-1e15 < v && v < 1e15) {
        double whole = trunc(v);
        if (whole == v) /* str(int(v)): exact below 1e15; 0 for -0.0 */
            return integer_text((long long)whole);
    } else if (isnan(v)) {
        return PyUnicode_FromString("nan");
    } else if (isinf(v)) {
        return PyUnicode_FromString(v > 0 ? "inf" : "-inf");
    }
    char *text = PyOS_double_to_string(v, 'g', 12, 0, NULL); /* format(v, ".12g") */
    if (text == NULL) return NULL;
    if (strchr(text, 'e') == NULL || fabs(v) >= 1.0) return taken(text, 0);
    PyMem_Free(text); /* small values in fixed point: f"{v:.12f}", stripped */
    text = PyOS_double_to_string(v, 'f', 12, 0, NULL);
    return text == NULL ? NULL : taken(text, 1);
}

static int is_digit(Py_UCS4 c) { return '0' <= c && c <= '9'; }

/* The end of a slot's number -?([0-9]+\.?[0-9]*|\.[0-9]+) starting at i, or -1. */
static Py_ssize_t number_end(int kind, const void *data, Py_ssize_t n, Py_ssize_t i) {
    if (i < n && PyUnicode_READ(kind, data, i) == '-') i++;
    if (i < n && is_digit(PyUnicode_READ(kind, data, i))) {
        while (i < n && is_digit(PyUnicode_READ(kind, data, i))) i++;
        if (i < n && PyUnicode_READ(kind, data, i) == '.') i++;
        while (i < n && is_digit(PyUnicode_READ(kind, data, i))) i++;
        return i;
    }
    if (i + 1 < n && PyUnicode_READ(kind, data, i) == '.'
        && is_digit(PyUnicode_READ(kind, data, i + 1))) {
        i++;
        while (i < n && is_digit(PyUnicode_READ(kind, data, i))) i++;
        return i;
    }
    return -1;
}

/* Appends line[start:end] to list; -1 on failure. */
static int append_part(PyObject *list, PyObject *line, Py_ssize_t start, Py_ssize_t end) {
    PyObject *part = PyUnicode_Substring(line, start, end);
    if (part == NULL) return -1;
    int r = PyList_Append(list, part);
    Py_DECREF(part);
    return r;
}

/* The line with each slot's number (line[cuts[2k]:cuts[2k+1]]) replaced by a NUL. */
static PyObject *shape_of(PyObject *line, const Py_ssize_t *cuts, Py_ssize_t n_slots) {
    Py_ssize_t n = PyUnicode_GET_LENGTH(line), size = n;
    for (Py_ssize_t k = 0; k < n_slots; k++) size -= cuts[2 * k + 1] - cuts[2 * k] - 1;
    PyObject *shape = PyUnicode_New(size, PyUnicode_MAX_CHAR_VALUE(line));
    if (shape == NULL) return NULL;
    int kind = PyUnicode_KIND(shape);
    void *data = PyUnicode_DATA(shape);
    Py_ssize_t from = 0, to = 0;
    for (Py_ssize_t k = 0; k <= n_slots; k++) {
        Py_ssize_t stop = k < n_slots ? cuts[2 * k] : n;
        if (stop > from && PyUnicode_CopyCharacters(shape, to, line, from, stop - from) < 0) {
            Py_DECREF(shape);
            return NULL;
        }
        to += stop - from;
        if (k < n_slots) {
            PyUnicode_WRITE(kind, data, to++, 0);
            from = cuts[2 * k + 1];
        }
    }
    return shape;
}

static PyObject *split_slots(PyObject *self, PyObject *line) {
    (void)self;
    if (!PyUnicode_Check(line)) {
        PyErr_Format(PyExc_TypeError, "expected str, got %.80s", Py_TYPE(line)->tp_name);
        return NULL;
    }
    int kind = PyUnicode_KIND(line);
    const void *data = PyUnicode_DATA(line);
    Py_ssize_t n = PyUnicode_GET_LENGTH(line), n_slots = 0, room = 16;
    PyObject *values = PyList_New(0), *shape = NULL, *out = NULL;
    Py_ssize_t local[32], *cuts = local; /* start and end of each number */
    if (values == NULL) return NULL;
    if (PyUnicode_FindChar(line, 0, 0, n, 1) >= 0) { /* a NUL of its own: no shape */
        out = PyTuple_Pack(2, Py_None, values);
        goto done;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        Py_UCS4 c = PyUnicode_READ(kind, data, i);
        if (c != '=' && c != 'O' && c != 'o') continue;
        Py_ssize_t end = number_end(kind, data, n, i + 1);
        if (end < 0) continue;
        if (n_slots == room) {
            Py_ssize_t *more = PyMem_Malloc(4 * room * sizeof *more);
            if (more == NULL) {
                PyErr_NoMemory();
                goto done;
            }
            memcpy(more, cuts, 2 * room * sizeof *more);
            if (cuts != local) PyMem_Free(cuts);
            cuts = more;
            room *= 2;
        }
        cuts[2 * n_slots] = i + 1;
        cuts[2 * n_slots + 1] = end;
        n_slots++;
        if (append_part(values, line, i + 1, end) < 0) goto done;
        i = end - 1;
    }
    shape = shape_of(line, cuts, n_slots);
    if (shape != NULL) out = PyTuple_Pack(2, shape, values);
done:
    if (cuts != local) PyMem_Free(cuts);
    Py_XDECREF(shape);
    Py_DECREF(values);
    return out;
}

/* 1 for a character of a plain decimal: a digit, a sign, a point */
static int plain_char(char c) {
    return ('0' <= c && c <= '9') || c == '+' || c == '-' || c == '.';
}

/* The powers of ten up to 10**19, all exact doubles (every one to 10**22 is). */
static const double exact_tens[] = {
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9,
    1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19,
};
#define MAX_EXACT_INT 9007199254740992ULL /* 2**53 */

/* 1 and *out for [+-]?(digits[.digits]|.digits) of at most 19 digits (so at most 19 after
 * the point, and no overflow of 64 bits) that, read as one integer, fit in 53 bits; else 0.
 * Such a decimal is that integer over a power of ten, both exact doubles, and one IEEE
 * division rounds their quotient correctly: the double the correctly rounded
 * PyOS_string_to_double gives, in a few dozen instructions where it takes several hundred.
 * The cycle's replies are all such. */
static int exact_decimal(const char *s, Py_ssize_t n, double *out) {
    Py_ssize_t i = 0;
    int negative = 0, digits = 0, after_point = 0, point = 0;
    unsigned long long m = 0;
    if (i < n && (s[i] == '+' || s[i] == '-')) negative = s[i++] == '-';
    for (; i < n; i++) {
        char c = s[i];
        if ('0' <= c && c <= '9') {
            if (++digits > 19) return 0;
            m = 10 * m + (unsigned long long)(c - '0');
            after_point += point;
        } else if (c == '.' && !point) {
            point = 1;
        } else {
            return 0;
        }
    }
    if (digits == 0 || m > MAX_EXACT_INT) return 0;
    double v = (double)m / exact_tens[after_point];
    *out = negative ? -v : v;
    return 1;
}

/* The float of one str, or -1 with *plain = 0 when it is not a plain decimal float() reads. */
static double plain_value(PyObject *line, int *plain) {
    *plain = 0;
    Py_ssize_t n = PyUnicode_GET_LENGTH(line);
    if (n == 0 || !PyUnicode_IS_ASCII(line)) return -1.0;
    const char *text = (const char *)PyUnicode_DATA(line); /* NUL-terminated */
    double v;
    if (exact_decimal(text, n, &v)) {
        *plain = 1;
        return v;
    }
    for (Py_ssize_t i = 0; i < n; i++)
        if (!plain_char(text[i])) return -1.0;
    v = PyOS_string_to_double(text, NULL, NULL); /* what float() reads */
    if (v == -1.0 && PyErr_Occurred()) {
        if (PyErr_ExceptionMatches(PyExc_ValueError))
            PyErr_Clear(); /* "1-2", "." : not a number, so not plain */
        return -1.0;
    }
    *plain = 1;
    return v;
}

static PyObject *plain_floats(PyObject *self, PyObject *arg) {
    (void)self;
    PyObject *lines = PySequence_Fast(arg, "plain_floats() takes a sequence of str");
    if (lines == NULL) return NULL;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(lines);
    PyObject **items = PySequence_Fast_ITEMS(lines);
    PyObject *out = NULL;
    for (Py_ssize_t i = 0; i < n; i++) /* as str.join: every item a str, or TypeError */
        if (!PyUnicode_Check(items[i])) {
            PyErr_Format(PyExc_TypeError, "sequence item %zd: expected str instance, %.80s found",
                         i, Py_TYPE(items[i])->tp_name);
            goto done;
        }
    out = PyList_New(n);
    for (Py_ssize_t i = 0; out != NULL && i < n; i++) {
        int plain;
        double v = plain_value(items[i], &plain);
        PyObject *value = plain ? PyFloat_FromDouble(v) : NULL;
        if (value == NULL) {
            Py_CLEAR(out);
            if (!PyErr_Occurred()) out = Py_NewRef(Py_None);
            break;
        }
        PyList_SET_ITEM(out, i, value);
    }
done:
    Py_DECREF(lines);
    return out;
}

/* A growing ASCII text, in its own array until it outgrows it (the cycle's line never does,
 * so writing it allocates nothing but the str it becomes). */
typedef struct {
    char *text;
    Py_ssize_t size, used;
    char local[512];
} Text;

static void text_init(Text *t) {
    t->text = t->local;
    t->size = sizeof t->local;
    t->used = 0;
}

static void text_free(Text *t) {
    if (t->text != t->local) PyMem_Free(t->text);
}

static int text_room(Text *t, Py_ssize_t more) {
    if (t->used + more <= t->size) return 0;
    Py_ssize_t size = 2 * (t->used + more);
    char *text = PyMem_Malloc((size_t)size);
    if (text == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    memcpy(text, t->text, (size_t)t->used);
    text_free(t);
    t->text = text;
    t->size = size;
    return 0;
}

static int text_add(Text *t, const char *s, Py_ssize_t n) {
    if (text_room(t, n) < 0) return -1;
    memcpy(t->text + t->used, s, (size_t)n);
    t->used += n;
    return 0;
}

static int text_add_str(Text *t, PyObject *s) {
    if (!PyUnicode_Check(s) || !PyUnicode_IS_ASCII(s)) {
        PyErr_SetString(PyExc_TypeError, "fixed_line() parts must be ASCII str");
        return -1;
    }
    return text_add(t, (const char *)PyUnicode_DATA(s), PyUnicode_GET_LENGTH(s));
}

/* The digits of u, with a point before the last `decimals` of them (zero-padded so that
 * one digit stands before the point). */
static int text_add_fixed(Text *t, unsigned long long u, int negative, int decimals) {
    char digits[24];
    char *p = decimal_digits(u, digits + sizeof digits, decimals + 1);
    int count = (int)(digits + sizeof digits - p);
    if (text_room(t, count + 2) < 0) return -1;
    if (negative) t->text[t->used++] = '-';
    int whole = count - decimals;
    memcpy(t->text + t->used, p, (size_t)whole);
    t->used += whole;
    if (decimals > 0) {
        t->text[t->used++] = '.';
        memcpy(t->text + t->used, p + whole, (size_t)decimals);
        t->used += decimals;
    }
    return 0;
}

#define MAX_FIXED_DECIMALS 4 /* 5**4 times a 53-bit mantissa fits in 63 bits */
#define FIXED_LIMIT 2147483648.0 /* 2**31: the shift below is then always to the right */

/* f"{v:.{decimals}f}": for |v| < 2**31 from v's exact binary value, m * 2**e, times 10**d
 * = m * 5**d * 2**(e + d) as one 64-bit integer shifted right, rounded half to even, as
 * the correctly rounding dtoa does; anything else by PyOS_double_to_string itself. */
static int text_add_value(Text *t, double v, int decimals) {
    if (!(fabs(v) < FIXED_LIMIT)) { /* also NaN */
        char *s = PyOS_double_to_string(v, 'f', decimals, 0, NULL);
        if (s == NULL) return -1;
        int failed = text_add(t, s, (Py_ssize_t)strlen(s));
        PyMem_Free(s);
        return failed;
    }
    int e;
    double f = frexp(fabs(v), &e); /* |v| = f * 2**e, f in [0.5, 1) or 0 */
    unsigned long long scaled = (unsigned long long)ldexp(f, 53);
    for (int i = 0; i < decimals; i++) scaled *= 5;
    int shift = 53 - e - decimals; /* > 0 below 2**31 */
    unsigned long long q = 0;
    if (shift < 64) {
        q = scaled >> shift;
        unsigned long long rest = scaled & ((1ULL << shift) - 1), half = 1ULL << (shift - 1);
        if (rest > half || (rest == half && (q & 1))) q++;
    } /* else less than half the last place: 0 */
    return text_add_fixed(t, q, signbit(v) != 0, decimals);
}

static PyObject *fixed_line(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *parts_arg, *values_arg, *last;
    int decimals;
    static PyObject *integer_spec = NULL; /* "d", as in f"{last:d}" */
    if (!PyArg_ParseTuple(args, "OOiO:fixed_line", &parts_arg, &values_arg, &decimals, &last))
        return NULL;
    if (integer_spec == NULL && (integer_spec = PyUnicode_InternFromString("d")) == NULL)
        return NULL;
    if (decimals < 0 || decimals > MAX_FIXED_DECIMALS) {
        PyErr_Format(PyExc_ValueError, "fixed_line() takes 0 to %d decimals",
                     MAX_FIXED_DECIMALS);
        return NULL;
    }
    PyObject *parts = PySequence_Fast(parts_arg, "fixed_line() parts must be a sequence");
    if (parts == NULL) return NULL;
    PyObject *values = PySequence_Fast(values_arg, "fixed_line() values must be a sequence");
    PyObject *out = NULL, *last_text = NULL;
    Text t;
    text_init(&t);
    if (values == NULL) goto done;
    Py_ssize_t n = PySequence_Fast_GET_SIZE(values);
    PyObject **part = PySequence_Fast_ITEMS(parts), **value = PySequence_Fast_ITEMS(values);
    if (PySequence_Fast_GET_SIZE(parts) != n + 2) {
        PyErr_SetString(PyExc_ValueError, "fixed_line() needs two parts more than values");
        goto done;
    }
    if (text_add_str(&t, part[0]) < 0) goto done;
    for (Py_ssize_t i = 0; i < n; i++) {
        double v = PyFloat_AsDouble(value[i]);
        if ((v == -1.0 && PyErr_Occurred()) || text_add_value(&t, v, decimals) < 0
            || text_add_str(&t, part[i + 1]) < 0)
            goto done;
    }
    last_text = PyObject_Format(last, integer_spec);
    if (last_text == NULL || text_add_str(&t, last_text) < 0
        || text_add_str(&t, part[n + 1]) < 0)
        goto done;
    out = PyUnicode_FromStringAndSize(t.text, t.used);
done:
    text_free(&t);
    Py_XDECREF(last_text);
    Py_XDECREF(values);
    Py_DECREF(parts);
    return out;
}

/* run_plan: the operations of hil_sim.plans.compiled_program, in its order. */
enum { OP_AMP_BIT, OP_OPEN_LOOP, OP_SET_P, OP_MOTOR_READ, OP_P_READ };
#define MAX_PLAN_SLOTS 64

static PyObject *s_motors, *s_p, *s_mdefs, *s_cs, *s_runner, *s_motor, *s_mode,
    *s_open_loop_pct, *s_zero, *s_one;

/* The motor the op names (its item 1) in st.motors, borrowed; NULL when there is none. */
static PyObject *op_motor(PyObject *op, PyObject *motors) {
    return PyDict_GetItemWithError(motors, PyTuple_GET_ITEM(op, 1));
}

/* 1 when o is an int in [0, size), else 0. */
static int valid_index(PyObject *o, Py_ssize_t size) {
    Py_ssize_t i = PyLong_AsSsize_t(o);
    if (i == -1 && PyErr_Occurred()) {
        PyErr_Clear();
        return 0;
    }
    return 0 <= i && i < size;
}

/* 1 when every coordinate system of st.cs is without a running program, 0 else, -1 error. */
static int none_running(PyObject *cs) {
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (PyDict_Next(cs, &pos, &key, &value)) {
        PyObject *runner = PyObject_GetAttr(value, s_runner);
        if (runner == NULL) return -1;
        int idle = runner == Py_None;
        Py_DECREF(runner);
        if (!idle) return 0;
    }
    return 1;
}

/* What may refuse or read differently is checked first, so that a line either runs whole
 * here or is left untouched to the steps: the slots' numbers finite, no program running when
 * the line writes an output, each Mn still the definition compiled, each motor and P-variable
 * there. Returns 1 to run, 0 to leave, -1 on error. */
static int plan_ready(PyObject *ops, int opens, PyObject *values, PyObject *motors,
                      PyObject *p, PyObject *mdefs, PyObject *cs, PyObject *amp_bits,
                      double *numbers) {
    Py_ssize_t n_slots = PyList_GET_SIZE(values);
    if (n_slots > MAX_PLAN_SLOTS) return 0;
    for (Py_ssize_t i = 0; i < n_slots; i++) {
        PyObject *text = PyList_GET_ITEM(values, i);
        int plain;
        if (!PyUnicode_Check(text)) return 0;
        numbers[i] = plain_value(text, &plain);
        if (!plain) return PyErr_Occurred() ? -1 : 0;
        if (!isfinite(numbers[i])) return 0; /* hundreds of digits: the steps refuse it */
    }
    if (opens) {
        int idle = none_running(cs);
        if (idle <= 0) return idle;
    }
    Py_ssize_t n_ops = PyTuple_GET_SIZE(ops);
    for (Py_ssize_t i = 0; i < n_ops; i++) {
        PyObject *op = PyTuple_GET_ITEM(ops, i);
        if (!PyTuple_Check(op) || PyTuple_GET_SIZE(op) < 2) return 0;
        long kind = PyLong_AsLong(PyTuple_GET_ITEM(op, 0));
        if (kind == -1 && PyErr_Occurred()) return -1;
        if (kind != OP_P_READ && PyTuple_GET_SIZE(op) < 3) return 0;
        if (kind == OP_OPEN_LOOP || kind == OP_MOTOR_READ) {
            if (op_motor(op, motors) == NULL) return PyErr_Occurred() ? -1 : 0;
            if (kind == OP_OPEN_LOOP && !valid_index(PyTuple_GET_ITEM(op, 2), n_slots))
                return 0;
        } else if (kind == OP_AMP_BIT) {
            /* [definition, motor]: the definition last seen, and the motor whose amplifier
             * bit it is; a new definition is looked up (hashing one costs, comparing not) */
            PyObject *seen = PyTuple_GET_ITEM(op, 2);
            if (!PyList_Check(seen) || PyList_GET_SIZE(seen) != 2) return 0;
            PyObject *d = PyDict_GetItemWithError(mdefs, PyTuple_GET_ITEM(op, 1));
            if (d == NULL) return PyErr_Occurred() ? -1 : 0;
            if (d != PyList_GET_ITEM(seen, 0)) {
                PyObject *motor = PyDict_GetItemWithError(amp_bits, d);
                if (motor == NULL) return PyErr_Occurred() ? -1 : 0; /* read through memory */
                if (PyList_SetItem(seen, 0, Py_NewRef(d)) < 0
                    || PyList_SetItem(seen, 1, Py_NewRef(motor)) < 0)
                    return -1;
            }
            if (PyDict_GetItemWithError(motors, PyList_GET_ITEM(seen, 1)) == NULL)
                return PyErr_Occurred() ? -1 : 0;
        } else if (kind == OP_SET_P || kind == OP_P_READ) {
            if (!valid_index(PyTuple_GET_ITEM(op, 1), PyList_GET_SIZE(p))) return 0;
            if (kind == OP_SET_P && !valid_index(PyTuple_GET_ITEM(op, 2), n_slots)) return 0;
        } else {
            return PyErr_Occurred() ? -1 : 0;
        }
    }
    return 1;
}

/* #nO{v}: the open-loop state, then the output limited to +-100 % (hil_sim.servo.clamp_pct). */
static int open_loop(PyObject *m, PyObject *open_state, double v) {
    Py_ssize_t n = PyTuple_GET_SIZE(open_state);
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *pair = PyTuple_GET_ITEM(open_state, i);
        if (!PyTuple_Check(pair) || PyTuple_GET_SIZE(pair) != 2) {
            PyErr_SetString(PyExc_TypeError, "run_plan: the open-loop state is (name, value) pairs");
            return -1;
        }
        if (PyObject_SetAttr(m, PyTuple_GET_ITEM(pair, 0), PyTuple_GET_ITEM(pair, 1)) < 0)
            return -1;
    }
    PyObject *pct = PyFloat_FromDouble(v < -100.0 ? -100.0 : (v > 100.0 ? 100.0 : v));
    if (pct == NULL) return -1;
    int rc = PyObject_SetAttr(m, s_open_loop_pct, pct);
    Py_DECREF(pct);
    return rc;
}

/* The data line of one read op, a new reference (NULL on error). */
static PyObject *read_text(PyObject *op, long kind, PyObject *motors, PyObject *p,
                           PyObject *killed) {
    if (kind == OP_AMP_BIT) {
        PyObject *m = PyDict_GetItemWithError(motors, PyList_GET_ITEM(PyTuple_GET_ITEM(op, 2), 1));
        PyObject *mode = m == NULL ? NULL : PyObject_GetAttr(m, s_mode);
        if (mode == NULL) return NULL;
        PyObject *text = Py_NewRef(mode == killed ? s_zero : s_one);
        Py_DECREF(mode);
        return text;
    }
    if (kind == OP_P_READ)
        return format_value(NULL, PyList_GET_ITEM(p, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 1))));
    PyObject *m = op_motor(op, motors);
    PyObject *value = m == NULL ? NULL : PyObject_GetAttr(m, PyTuple_GET_ITEM(op, 2));
    if (value == NULL) return NULL;
    PyObject *text = format_value(NULL, value);
    Py_DECREF(value);
    return text;
}

static int run_ops(PyObject *ops, PyObject *motors, PyObject *p, PyObject *killed,
                   PyObject *open_state, const double *numbers, PyObject *out) {
    Py_ssize_t n_ops = PyTuple_GET_SIZE(ops), line = 0;
    for (Py_ssize_t i = 0; i < n_ops; i++) {
        PyObject *op = PyTuple_GET_ITEM(ops, i);
        long kind = PyLong_AsLong(PyTuple_GET_ITEM(op, 0));
        if (kind == OP_OPEN_LOOP) {
            PyObject *m = op_motor(op, motors); /* there: plan_ready saw it, nothing ran since */
            if (m == NULL || open_loop(m, open_state,
                                       numbers[PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 2))]) < 0)
                return -1;
        } else if (kind == OP_SET_P) {
            PyObject *v = PyFloat_FromDouble(numbers[PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 2))]);
            if (v == NULL || PyList_SetItem(p, PyLong_AsSsize_t(PyTuple_GET_ITEM(op, 1)), v) < 0)
                return -1;
        } else {
            PyObject *text = read_text(op, kind, motors, p, killed);
            if (text == NULL) return -1;
            if (line >= PyList_GET_SIZE(out)) {
                Py_DECREF(text);
                PyErr_SetString(PyExc_ValueError, "run_plan: more reads than the program says");
                return -1;
            }
            PyList_SET_ITEM(out, line++, text);
        }
    }
    if (line != PyList_GET_SIZE(out)) {
        PyErr_SetString(PyExc_ValueError, "run_plan: fewer reads than the program says");
        return -1;
    }
    return 0;
}

static PyObject *run_plan(PyObject *self, PyObject *args) {
    (void)self;
    PyObject *program, *port, *values, *st;
    if (!PyArg_ParseTuple(args, "O!OO!O:run_plan", &PyTuple_Type, &program, &port,
                          &PyList_Type, &values, &st))
        return NULL;
    PyObject *ops, *killed, *open_state, *last, *amp_bits;
    int opens;
    Py_ssize_t n_reads;
    if (!PyArg_ParseTuple(program, "O!pnOO!OO!:run_plan program", &PyTuple_Type, &ops, &opens,
                          &n_reads, &killed, &PyTuple_Type, &open_state, &last, &PyDict_Type,
                          &amp_bits))
        return NULL;
    PyObject *motors = PyObject_GetAttr(st, s_motors), *p = PyObject_GetAttr(st, s_p);
    PyObject *mdefs = PyObject_GetAttr(st, s_mdefs), *cs = PyObject_GetAttr(st, s_cs);
    PyObject *out = NULL;
    double numbers[MAX_PLAN_SLOTS];
    if (motors == NULL || p == NULL || mdefs == NULL || cs == NULL) goto done;
    if (!PyDict_Check(motors) || !PyList_Check(p) || !PyDict_Check(mdefs) || !PyDict_Check(cs)) {
        out = Py_NewRef(Py_None);
        goto done;
    }
    int ready = plan_ready(ops, opens, values, motors, p, mdefs, cs, amp_bits, numbers);
    if (ready <= 0) {
        if (ready == 0) out = Py_NewRef(Py_None);
        goto done;
    }
    out = PyList_New(n_reads);
    if (out == NULL) goto done;
    if (run_ops(ops, motors, p, killed, open_state, numbers, out) < 0
        || (last != Py_None && PyObject_SetAttr(port, s_motor, last) < 0))
        Py_CLEAR(out);
done:
    Py_XDECREF(motors);
    Py_XDECREF(p);
    Py_XDECREF(mdefs);
    Py_XDECREF(cs);
    return out;
}

static PyMethodDef methods[] = {
    {"format_value", format_value, METH_O,
     "format_value(value) -> the number as the emulated PMAC prints it"},
    {"split_slots", split_slots, METH_O,
     "split_slots(line) -> (shape, numbers): the line with a NUL for each slot's number "
     "(None if it has a NUL of its own), and the numbers"},
    {"plain_floats", plain_floats, METH_O,
     "plain_floats(lines) -> the floats of a list of plain decimals, or None"},
    {"fixed_line", fixed_line, METH_VARARGS,
     "fixed_line(parts, values, decimals, last) -> the parts with each value to decimals "
     "places and the int last between them"},
    {"run_plan", run_plan, METH_VARARGS,
     "run_plan(program, port, values, state) -> the data lines of a planned line run here, "
     "or None, having changed nothing, where its steps must run it"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_pmactext",
    "The PMAC text of the control cycle, compiled: the emulator's number printing and its "
    "cut of a line into shape and numbers, the loop's writing of its line and reading of "
    "plain decimals, as their Python references do them.",
    -1, methods,
};

PyMODINIT_FUNC PyInit__pmactext(void) {
    struct { PyObject **name; const char *text; } names[] = {
        {&s_motors, "motors"}, {&s_p, "p"}, {&s_mdefs, "mdefs"}, {&s_cs, "cs"},
        {&s_runner, "runner"}, {&s_motor, "motor"}, {&s_mode, "mode"},
        {&s_open_loop_pct, "open_loop_pct"}, {&s_zero, "0"}, {&s_one, "1"},
    };
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++)
        if ((*names[i].name = PyUnicode_InternFromString(names[i].text)) == NULL) return NULL;
    return PyModule_Create(&module);
}
